"""diagbench/diagnosis"""
