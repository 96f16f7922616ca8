"""What the nodes exchange: messages, tables, CDR, stamps, diagnostics."""
