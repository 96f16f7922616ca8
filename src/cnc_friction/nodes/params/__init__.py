"""The nodes' parameters: declared, described, ranged; params files."""
