"""diagbench/simulation"""
