"""Learning controllers for MULLAYA with PILCO: features, policy controllers, datasets from dive
logs, training between dives, and campaigns. The generic PILCO library is :mod:`hil.pilco`."""
