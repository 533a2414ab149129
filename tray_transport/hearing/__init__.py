"""Hearing the slide: spectrograms, the slip onset (offline and streaming), checks on a live
audio stream, the audio sources of the microphone capture.

Imports model, physics, data and resources; no rclpy."""
