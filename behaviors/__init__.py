"""behaviors"""
