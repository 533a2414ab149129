# An object resting on the tray, as the planner and the simulator see it.

# Unique name of the object within one request, e.g. "cube".
string name

# Contact material of the object's base, e.g. "PLA" or "glass"; selects a learned friction model.
string material

# Centroid of the object in the `tray` frame (origin at the centre of the tray's top
# surface, z along the outward normal), in metres. z is the centroid's height above the surface.
geometry_msgs/Point centroid

# Mass in kilograms (> 0). The friction constraint does not depend on it; the simulator does.
float64 mass

# Static friction coefficient between object and tray (dimensionless, 0 < mu_s <= 2),
# as measured by tilting the tray (mu_s = tan(theta_min)).
float64 mu_s
