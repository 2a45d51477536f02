"""Configuration loading and validation, and result files."""
