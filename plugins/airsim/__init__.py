"""(being written: this plugin registers nothing yet)"""
