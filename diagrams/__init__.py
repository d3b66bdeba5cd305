"""Diagram builders and runnable scripts."""
