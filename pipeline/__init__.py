"""Replication pipeline for Zhao & Lan, *An integrated design of robust
decentralized observer and controller for load frequency control*."""

__version__ = "0.1.0"
