"""Design and analysis on the model: LQR of the wheel loops, linearisation, Nyquist (Fig. 7), the roll-gain design."""
