"""The slave controller's held parts."""
