"""Rolling-tire state from the elastically supported cylindrical shell analog."""
