"""The command line: click commands that parse, call one library function and format the result.

Nothing here is imported by the rest of pedictl. Kept empty: ``pedictl --help`` imports only
what the commands' options need.
"""
