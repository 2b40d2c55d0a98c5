"""Laws written by a user who read only the README and the exam, one per exercise."""
