"""What every command shares with the shell: argument parsing whose errors are one line
(`args`), outputs staged and moved into place all or nothing (`output`), and SIGTERM taken as
Ctrl-C so that an interrupted command leaves nothing half-written (`signals`)."""
