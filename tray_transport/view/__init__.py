"""The live view of a cell: what a person sees of it in a browser (`tray-transport view`).

cell_state reduces the cell's streams to what is drawn (the arm's links, the microphone's
spectrogram, the friction margin along the executing motion) without rclpy; page draws it with
viser (a web page served on 127.0.0.1). tray_transport.ros.view_node feeds it from the topics or
from a bag. Imports model, physics and resources; no rclpy.
"""
