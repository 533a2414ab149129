# A block of contact-microphone samples.

# stamp: capture time of the chunk's first sample (ROS time of the ADC, not of publication).
# frame_id: the microphone's mounting frame, normally "tray".
std_msgs/Header header

# Sampling rate in Hz (44100 for the contact microphone).
uint32 sample_rate

# Number of interleaved channels (>= 1).
uint16 channels

# Index of this chunk's first frame counted from capture start (frames, not samples),
# so that a gap between chunks shows as a jump of more than the previous chunk's length.
uint64 first_sample_index

# Samples as float32 in [-1, 1] full scale, interleaved by channel
# (len(data) = frames * channels).
float32[] data
