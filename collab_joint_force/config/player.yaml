# Defaults of the player node (generated from its schema by
# tools/gen_config.py; test/test_config.py checks the two agree).
player:
  ros__parameters:
    # bag directory (with metadata.yaml) or .mcap file to play, read-only at run time
    bag: ''
    # playback speed factor [0.001, 1000], read-only at run time
    rate: 1.0
    # topics to play (fnmatch patterns, * = every topic), read-only at run time
    topics: ["*"]
    # start this far into the bag [s] [0, 1e+09], read-only at run time
    start_offset: 0.0
    # play again from the start when done, read-only at run time
    loop: false
    # publish /clock at this rate (0 = off) [Hz] [0, 10000], read-only at run time
    clock_rate: 0.0
    # wait this long before playing [s] [0, 1e+06], read-only at run time
    delay: 0.0
    # wait up to this long for subscribers to the played topics to be discovered and matched before the first message (0 = do not wait) [s] [0, 60], read-only at run time
    wait_for_subscribers: 5.0
