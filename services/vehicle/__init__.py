"""The vehicle: simulator and mission logic with re-routing (paper section 4.3; issue 5)."""
