# The synthetic contact microphone of the simulated workcell (tray_transport/sim/contact_mic.py).
# Amplitudes are RMS in full scale (1.0 = int16 32767).
sample_rate: 44100                          # Hz
mode_frequencies: [95.0, 240.0, 610.0, 1450.0]  # Hz, tray structure modes
mode_quality: [25.0, 25.0, 30.0, 40.0]      # Q of each mode
mode_gains: [1.0, 0.7, 0.4, 0.2]
speed_gain: 0.02                            # structure excitation per m/s of tray speed
jerk_gain: 0.0002                           # ... per m/s^3 of tray jerk
motor_base_hz: 120.0                        # motor/gear tone at rest
motor_hz_per_rad_s: 300.0                   # its rise with the fastest joint's speed
motor_gain: 0.002                           # its amplitude per rad/s
friction_band: [1000.0, 12000.0]            # Hz, sliding friction noise
friction_gain: 0.02                         # per N (m/s)^0.75
slip_exponent: 0.75
burst_gain: 0.03                            # click peak per N of normal force, at onset and arrest
burst_duration: 0.004                       # s
highpass_hz: 30.0                           # piezo
noise_floor_dbfs: -70.0
