"""drumopt.surrogate"""
