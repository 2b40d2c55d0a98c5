"""The exam's closed forms, one module per robot, with the errata applied. No MuJoCo here."""
