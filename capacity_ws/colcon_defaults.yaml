# colcon reads this file when run from capacity_ws/ (launch_scripts/setup.sh does so):
# the workspace builds the packages of the repository's src/ in place, no copy.
build:
  base-paths: ["../src"]
  symlink-install: true
  event-handlers: ["console_cohesion-", "summary+", "status-", "desktop_notification-", "terminal_title-"]
  cmake-args: ["-DBUILD_TESTING=OFF", "-DCMAKE_BUILD_TYPE=Release"]
list:
  base-paths: ["../src"]
test:
  base-paths: ["../src"]
