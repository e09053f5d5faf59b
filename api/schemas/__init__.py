"""Pydantic schemas of the HTTP API: actions (what clients send) and responses (what they get)."""
