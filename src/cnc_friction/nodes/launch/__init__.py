"""Starting the nodes: one process (lock step) or one each."""
