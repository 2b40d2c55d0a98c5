"""Control laws of the exam, one per module; each reads like the exam's equations."""
