"""Batched environments with gymnasium and rsl_rl adapters."""
