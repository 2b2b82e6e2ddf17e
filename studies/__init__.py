"""drumopt.studies"""
