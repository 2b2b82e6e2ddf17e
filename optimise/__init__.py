"""drumopt.optimise"""
