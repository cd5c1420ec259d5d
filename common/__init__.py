"""Shared by more than one service: geometry, the current field (eq. 5), scenarios, validation."""
