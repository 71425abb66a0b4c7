"""The shared layer of the tools: what two or more features use, and nothing of any feature."""
