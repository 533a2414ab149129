# A harder synthetic contact microphone: what a real tray adds to config/contact_mic.yaml (a structure-borne
# background across 2-12 kHz rising with speed, resonances, a gear whine, the slip at a set slip-to-background
# ratio, gain drift, knocks and bursts without slips). The hearing benchmark (bench/bench_hearing.py) uses it;
# the mock driver does with contact_mic_config set to this file. Amplitudes are RMS in full scale (1.0 = int16
# 32767). SBR: slip-to-background power ratio in 2-12 kHz over a slip (tray_transport/sim/contact_mic.py).
sample_rate: 44100                          # Hz (48000 works the same)
mode_frequencies: [95.0, 240.0, 610.0, 1450.0]  # Hz, tray structure modes
mode_quality: [25.0, 25.0, 30.0, 40.0]      # Q of each mode
mode_gains: [1.0, 0.7, 0.4, 0.2]
speed_gain: 0.02                            # structure excitation per m/s of tray speed
jerk_gain: 0.0002                           # ... per m/s^3 of tray jerk
motor_base_hz: 120.0                        # motor/gear tone at rest
motor_hz_per_rad_s: 300.0                   # its rise with the fastest joint's speed
motor_gain: 0.002                           # its amplitude per rad/s
friction_band: [1000.0, 12000.0]            # Hz, sliding friction noise
friction_gain: 0.02                         # per N (m/s)^0.75 (when slip_to_background_db is null)
slip_exponent: 0.75
burst_gain: 0.003                           # click peak per N of normal force, at slip onset and arrest
burst_duration: 0.004                       # s
highpass_hz: 30.0                           # piezo
noise_floor_dbfs: -70.0
# Structure-borne background across 2-12 kHz, rising with the tray's motion, with resonances.
background_gain: 0.002                      # RMS per (m/s)^background_speed_exponent
background_speed_exponent: 1.2
background_acceleration_gain: 0.0002        # RMS per m/s^2
background_jerk_gain: 0.00002               # RMS per m/s^3
background_band: [1500.0, 14000.0]          # Hz, its broadband part
background_resonances: [2300.0, 3700.0, 5200.0, 7900.0, 10400.0]   # Hz
background_resonance_quality: [12.0, 10.0, 14.0, 9.0, 11.0]
background_resonance_gains: [1.0, 0.8, 0.6, 0.5, 0.4]
background_fluctuation_db: 0.5              # slow level wander, dB (standard deviation)
background_fluctuation_s: 0.1               # its correlation time, s
gear_hz_per_rad_s: 1800.0                   # gear whine: Hz per rad/s of the fastest joint, with harmonics
gear_gain: 0.0003                           # its amplitude per rad/s
gear_harmonics: [1.0, 0.5, 0.25]
slip_to_background_db: 0.0                  # the slip's level against the background (null: friction_gain)
slip_reference_drive: 0.1                   # N (m/s)^0.75 at which that holds
sbr_window_s: 0.05                          # s, the background's running mean
gain_db: 0.0                                # microphone chain gain
gain_drift_db: 0.5                          # slow drift, dB (standard deviation)
gain_drift_s: 30.0                          # its correlation time, s
knock_rate_hz: 0.05                         # knocks without slips, per second
knock_peak: [0.02, 0.2]                     # full scale, log-uniform
knock_decay_s: 0.0015                       # s
noise_burst_rate_hz: 0.05                   # noise bursts without slips, per second
noise_burst_rms: [0.002, 0.02]              # full scale RMS, log-uniform
noise_burst_duration_s: [0.02, 0.15]        # s
