"""Red Room (test stub)."""
