"""blindsearch.synth"""
