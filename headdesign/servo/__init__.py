"""Servo models of the HT-S-4315, identification from step logs, PID tuning (python-control)."""
