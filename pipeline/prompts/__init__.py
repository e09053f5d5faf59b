"""Prompt proposal: the built-in grammar proposer and an OpenAI-compatible chat endpoint."""
