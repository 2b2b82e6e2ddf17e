"""drumopt DEM engine."""
