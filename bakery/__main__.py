import bakery._startup  # noqa: F401 -- first: a Ctrl-C while the CLI starts exits 130
from bakery.worker.client import main

main()
