"""blindsearch.control"""
