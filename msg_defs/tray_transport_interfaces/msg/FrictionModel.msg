# A learned friction model mu = alpha(|v|) * mu_s, announced by the trainer.

# stamp: when the model was trained.
std_msgs/Header header

# Name of the model (a planner request selects it by this name), e.g. "pla".
string name

# Monotonic version of the model under this name (1 for the first training).
uint32 version

# Contact material the model was trained for, and the static friction coefficient used.
string material
float64 mu_s

# alpha(|v|) sampled on a grid: speeds of the tray in m/s (increasing), alphas dimensionless.
float64[] speeds
float64[] alphas

# Absolute path of the weights file that holds the full model.
string weights_path

# Number of slip samples it was trained on, and its validation RMSE of alpha (dimensionless).
uint32 num_training_samples
float64 validation_error
