"""The learning supervisor's held parts (the host side)."""
