"""Tests of the episode log layer (hil.logs) and the review/recover commands."""
