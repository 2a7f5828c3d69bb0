"""blindsearch.viz"""
