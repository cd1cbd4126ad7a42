"""diagbench/core"""
