from lib import *
save("plain", grid(1).mesh())
save("grid40", grid(40).mesh())
save("grid40-pinch", add_pinch(grid(40)).mesh())
