"""The base every service builds on: messages, keys, the topic and process tables, the bus, scenes."""
