"""Simulated vehicle and scripted ground station for demos and end-to-end tests."""
