"""blindsearch.belief"""
