"""blindsearch.models"""
