# Contact surface of a planning task. z = 0 (flat) or z = amplitude * sin(2*pi*x / wavelength).
string FLAT = "flat"
string SINUSOID = "sinusoid"

string type          # FLAT or SINUSOID
float64 amplitude    # m (sinusoid only)
float64 wavelength   # m (sinusoid only, > 0)
