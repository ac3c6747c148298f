"""apps: the command-line programs (the only package that prints)."""
