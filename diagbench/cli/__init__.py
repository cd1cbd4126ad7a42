"""diagbench/cli"""
