"""diagbench/reporting"""
