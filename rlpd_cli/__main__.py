from rlpd_cli.cli import main

main()
