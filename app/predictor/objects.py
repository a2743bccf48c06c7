"""Knowledge of everyday objects: their usual parts and what each part is made of.

Pure Python (no numpy, no torch). Each category lists how people name it, its usual parts, the
materials of each part with weights (the first, heaviest one is the usual material; the others
are plausible alternatives) and, for most parts, a description without material words ("the
part you hold"). Material names are those of ``materials_table.TABLE`` (names or noun synonyms);
the physical values come from that table's handbook ranges, so this module only says *which*
material, never a number.

Format of ``_TEXT`` (parsed once at import):

    @group
    category name; synonym, synonym, ...
      part name = material weight, material weight | synonym, synonym | description; description

The categories of ``objects_more.TEXT`` (same format) and its families are added to these.

Splits (``split_of``): the held-out categories are never put in what the grounding looks up;
the test categories are looked up but never used to choose the grounding's knobs; the last
synonym of every part that has two or more is a held-out part name (evaluation only).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from app.predictor import objects_more
from app.predictor.materials_table import TABLE

_TEXT = """
@tools
claw hammer; hammer, carpenter's hammer, nail hammer
  head = steel 6, cast iron 2 | hammer head, striking head, claw | the heavy end that strikes the nail
  handle = wood 4, carbon fiber 1, steel 1 | grip, shaft, haft | the part you hold
sledgehammer; sledge hammer, sledge, demolition hammer
  head = steel 6, cast iron 2 | hammer head, striking head, block | the heavy block at the end
  handle = wood 4, carbon fiber 2 | shaft, grip, haft | the long part you swing it by
mallet; wooden mallet, rubber mallet, carpenter's mallet
  head = wood 4, rubber 3 | mallet head, striking head, face | the end that hits
  handle = wood 5 | grip, shaft, haft | the part you hold
ball-peen hammer; machinist hammer, ball pein hammer
  head = steel 6 | hammer head, peen, striking face | the rounded striking end
  handle = wood 4, carbon fiber 1 | grip, shaft | where your hand goes
screwdriver; flat screwdriver, phillips screwdriver
  shaft = steel 6 | blade, tip, shank | the thin rod that turns the screw
  handle = abs plastic 4, wood 1, rubber 1 | grip, hilt | the part you hold
wrench; spanner, adjustable wrench, monkey wrench
  body = steel 6 | jaw, head, shank | the part that grips the nut
  handle = steel 4, rubber 1 | grip, lever | where you hold it
pliers; pair of pliers, needle-nose pliers
  jaws = steel 6 | jaw, nose, tips | the part that pinches
  handles = rubber 3, steel 2, pvc 2 | grips, arms, handle | the parts you squeeze
handsaw; saw, hand saw, wood saw
  blade = steel 6 | saw blade, teeth, cutting edge | the toothed edge that cuts
  handle = wood 3, abs plastic 3 | grip, hilt | the part you hold
chisel; wood chisel, cold chisel
  blade = steel 6 | tip, cutting edge, bit | the sharp end
  handle = wood 4, abs plastic 2 | grip, butt | the end you strike
axe; hatchet, wood axe, felling axe
  head = steel 6, cast iron 1 | axe head, blade, bit | the sharp heavy end
  handle = wood 5, carbon fiber 1 | haft, helve, shaft | the long part you swing
crowbar; pry bar, wrecking bar
  bar = steel 6 | shaft, body, rod | the whole long lever
tape measure; measuring tape, tape rule
  case = abs plastic 5, steel 1 | housing, body, shell | the box you hold
  tape = steel 5 | blade, strip, ribbon | the strip that pulls out
utility knife; box cutter, craft knife, stanley knife
  blade = steel 6 | razor blade, edge, cutter | the sharp part that cuts
  body = abs plastic 3, aluminium 3 | handle, grip, casing | the part you hold
drill; power drill, cordless drill, electric drill
  body = abs plastic 5, nylon 1 | housing, casing, shell | the main case with the motor
  bit = steel 6 | drill bit, chuck, tip | the part that bores the hole
  battery = abs plastic 4 | battery pack, power pack | the block at the bottom
paintbrush; brush, paint brush, decorating brush
  bristles = nylon 4, plush fabric 1 | hairs, tip, brush head | the soft tip that holds the paint
  handle = wood 5, abs plastic 2 | grip, stick | the part you hold
trowel; hand trowel, masonry trowel
  blade = steel 6, stainless steel 2 | head, scoop, plate | the flat part that spreads
  handle = wood 4, abs plastic 2, rubber 1 | grip, hilt | the part you hold
ladder; step ladder, stepladder, extension ladder
  rails = aluminium 5, wood 2, carbon fiber 1 | side rails, stiles, frame | the two long sides
  rungs = aluminium 5, wood 2 | steps, treads, rung | the bars you climb on
vise; bench vise, vice, clamp
  jaws = cast iron 6, steel 2 | jaw, grip plates, mouth | the parts that clamp the work
  body = cast iron 6 | base, frame, bed | the heavy main block
anvil; blacksmith's anvil, forge anvil
  body = steel 5, cast iron 3 | block, face, horn | the heavy block you hammer on
@kitchenware
chef's knife; kitchen knife, cook's knife, carving knife
  blade = stainless steel 5, steel 3, ceramic 1 | knife blade, cutting edge, edge | the sharp part that cuts
  handle = wood 3, abs plastic 3, stainless steel 1 | grip, scales, hilt | the part you hold
bread knife; serrated knife, bread slicer
  blade = stainless steel 6 | serrated blade, edge, cutting edge | the toothed part that cuts
  handle = abs plastic 3, wood 3 | grip, hilt | the part you hold
spatula; turner, fish slice, pancake flipper
  blade = stainless steel 4, silicone 2, nylon 2 | head, flipper, paddle | the flat end that lifts food
  handle = stainless steel 4, wood 2, abs plastic 2 | grip, shaft | the part you hold
wooden spoon; cooking spoon, mixing spoon, stirring spoon
  bowl = wood 6, bamboo 2 | spoon head, scoop, head | the end that scoops
  handle = wood 6, bamboo 2 | grip, stick, shaft | the long part you hold
ladle; soup ladle, serving ladle
  bowl = stainless steel 6, nylon 1 | scoop, cup, head | the deep cup at the end
  handle = stainless steel 5, abs plastic 1 | grip, shaft | the long part you hold
whisk; egg beater, balloon whisk
  wires = stainless steel 6, silicone 1 | loops, tines, balloon | the loops that beat
  handle = stainless steel 4, abs plastic 2, wood 1 | grip, shaft | the part you hold
frying pan; skillet, fry pan, sauté pan
  pan = cast iron 3, aluminium 3, stainless steel 3 | body, base, cooking surface | what holds the food
  handle = stainless steel 4, abs plastic 2, wood 1 | grip, shaft | the part you hold
saucepan; sauce pan, pot, cooking pot
  body = stainless steel 5, aluminium 3, copper 1 | pot, base, vessel | the deep part that holds the food
  handle = stainless steel 4, abs plastic 2 | grip, handles | the part you hold
  lid = glass 3, stainless steel 3 | cover, top, cap | the top that closes it
wok; stir-fry pan, chinese wok
  pan = steel 5, cast iron 2, aluminium 1 | bowl, body, basin | the wide round part
  handle = wood 4, steel 2, abs plastic 1 | grip, handles | the part you hold
kettle; tea kettle, electric kettle, teakettle
  body = stainless steel 4, abs plastic 3, glass 1 | jug, vessel, pot | the part that holds the water
  water = water 6 | contents, filling, liquid | what is inside it
  handle = abs plastic 4, stainless steel 2 | grip, handles | the part you hold
colander; strainer, sieve, pasta strainer
  bowl = stainless steel 4, abs plastic 3 | basket, body, mesh | the holed basin
  handles = stainless steel 4, abs plastic 2 | handle, grips, ears | the parts you hold
cutting board; chopping board, bread board
  board = wood 4, bamboo 2, polypropylene 2 | slab, top, block | the flat slab you cut on
rolling pin; pastry roller, dough roller
  roller = wood 5, marble 1, stainless steel 1 | barrel, cylinder, drum | the round part that rolls
  handles = wood 5 | handle, grips, ends | the ends you hold
grater; cheese grater, box grater
  blade = stainless steel 6 | grating surface, teeth, face | the holed sheet that shreds
  handle = abs plastic 4, stainless steel 2 | grip, top | the part you hold
tongs; kitchen tongs, serving tongs
  arms = stainless steel 6 | legs, body, arm | the two long arms
  tips = silicone 3, stainless steel 3, nylon 2 | grippers, heads, ends | the ends that grab the food
peeler; vegetable peeler, potato peeler
  blade = stainless steel 6 | cutter, edge, slot | the slotted edge that peels
  handle = abs plastic 4, rubber 1, stainless steel 1 | grip, body | the part you hold
mixing bowl; baking bowl, prep bowl
  bowl = stainless steel 3, glass 3, ceramic 2, abs plastic 2 | basin, body, vessel | the round vessel
baking tray; baking sheet, cookie sheet, oven tray
  tray = aluminium 5, steel 3 | sheet, pan, plate | the flat metal sheet
  dough = dough 5 | cookies, batter, food | what lies on it
teapot; tea pot, tea kettle pot
  body = ceramic 6, cast iron 1, glass 1 | pot, vessel, belly | the round part holding the tea
  lid = ceramic 6 | cover, cap, top | the top that closes it
  spout = ceramic 6 | nozzle, beak, lip | the part the tea pours from
@tableware
plate; dinner plate, dish, side plate
  plate = ceramic 6, glass 1, abs plastic 1 | dish, body, surface | the flat round part
coffee mug; mug, tea mug, cup
  body = ceramic 6, stainless steel 1, glass 1 | cup, vessel, wall | the part that holds the drink
  handle = ceramic 6 | grip, loop, ear | the loop you hold
  coffee = water 5, milk 1 | drink, contents, liquid | what is inside it
wine glass; stemmed glass, goblet, champagne flute
  bowl = glass 6, acrylic 1 | cup, glass, chalice | the part that holds the wine
  stem = glass 6 | stalk, shank, leg | the thin part you hold
  base = glass 6 | foot, stand, bottom | the flat round bottom
drinking glass; tumbler, glass of water, water glass
  glass = glass 6, acrylic 1 | body, wall, vessel | the clear vessel
  water = water 5, milk 1 | drink, contents, liquid | what is inside it
fork; dinner fork, table fork
  tines = stainless steel 6, silver 1 | prongs, head, points | the pointed prongs
  handle = stainless steel 6, silver 1, wood 1 | grip, stem, shank | the part you hold
spoon; teaspoon, tablespoon, soup spoon
  bowl = stainless steel 6, silver 1 | head, scoop, spoon head | the end that scoops
  handle = stainless steel 6, silver 1 | grip, stem, shank | the part you hold
table knife; butter knife, dinner knife
  blade = stainless steel 6 | edge, cutting edge, knife blade | the part that cuts
  handle = stainless steel 5, wood 1, abs plastic 1 | grip, hilt | the part you hold
chopsticks; pair of chopsticks, chop sticks
  sticks = bamboo 4, wood 4, stainless steel 1 | chopstick, rods, stick | the two thin sticks
cereal bowl; bowl, soup bowl, rice bowl
  bowl = ceramic 6, glass 1, abs plastic 1 | dish, vessel, basin | the round dish
  food = rice 3, milk 2, water 2 | contents, soup, filling | what is inside it
pitcher; jug, water jug, carafe
  body = glass 4, ceramic 3, abs plastic 2 | vessel, jug, container | the vessel that holds the drink
  water = water 5, milk 2 | contents, drink, liquid | what is inside it
  handle = glass 4, ceramic 3 | grip, loop | the part you hold
salt shaker; salt cellar, pepper shaker
  body = glass 5, ceramic 2, acrylic 1 | jar, shaker, vessel | the container
  cap = stainless steel 5, abs plastic 2 | lid, top, cover | the holed top
  salt = sugar 6 | contents, grains, filling | what is inside it
serving tray; tray, platter, serving platter
  tray = wood 3, stainless steel 2, abs plastic 2, ceramic 1 | platter, board, base | the flat carrier
@furniture
dining chair; chair, kitchen chair, wooden chair
  seat = wood 4, abs plastic 1, leather 1, foam 1 | sitting surface, chair seat, bottom | the part you sit on
  back = wood 4, abs plastic 1 | backrest, chair back, back support | the part you lean on
  legs = wood 4, steel 2, aluminium 1 | chair legs, feet, leg | what it stands on
office chair; desk chair, swivel chair, computer chair
  seat = foam 5, leather 1 | cushion, seat cushion, seat pad | the padded part you sit on
  base = aluminium 3, nylon 3, steel 2 | star base, legs, foot | the wheeled star at the bottom
  back = nylon 3, foam 3, abs plastic 1 | backrest, back support, mesh back | the part you lean on
armchair; easy chair, recliner, lounge chair
  cushion = foam 5, plush fabric 2 | seat, pad, seat cushion | the soft part you sit on
  frame = wood 5, steel 1 | body, structure, skeleton | the hidden skeleton
  upholstery = plush fabric 4, leather 3 | cover, covering, fabric | the outer covering
stool; bar stool, step stool, kitchen stool
  seat = wood 5, abs plastic 1 | top, stool top, cushion | the part you sit on
  legs = wood 3, steel 3 | leg, feet, stand | what it stands on
bench; park bench, garden bench, wooden bench
  seat = wood 5, steel 1, concrete 1 | planks, slats, bench seat | the part you sit on
  legs = cast iron 3, steel 2, wood 2, concrete 1 | supports, frame, feet | what holds it up
dining table; table, kitchen table, coffee table
  top = wood 4, oak 1, glass 1, marble 1 | tabletop, table top, surface | the flat part on top
  legs = wood 4, steel 2, aluminium 1 | table legs, supports, base | what it stands on
desk; writing desk, office desk, work desk
  top = wood 5, oak 1 | desktop, work surface, surface | the flat part you work on
  legs = steel 3, wood 3 | frame, supports, base | what it stands on
  drawer = wood 4, abs plastic 1 | drawers, box, compartment | the box that slides out
bookshelf; bookcase, shelving unit, shelf unit
  shelves = wood 5, pine 1, steel 1 | shelf, boards, planks | the boards that hold the books
  frame = wood 5, steel 1 | sides, uprights, carcass | the upright sides
bed; double bed, single bed, bunk bed
  mattress = foam 5, plush fabric 1 | cushion, padding, pad | the soft part you sleep on
  frame = wood 4, steel 2 | bed frame, base, bedstead | the structure under it
  headboard = wood 4, plush fabric 1 | head, backboard, head end | the board behind your head
sofa; couch, settee, loveseat
  cushions = foam 5, plush fabric 2 | seat cushions, seat, pillows | the soft parts you sit on
  frame = wood 5, pine 1 | base, body, structure | the hidden structure
  cover = plush fabric 4, leather 3 | upholstery, fabric, covering | the outer covering
wardrobe; closet, armoire, cupboard
  body = wood 5, pine 1 | cabinet, carcass, frame | the big box
  doors = wood 5, glass 1 | door, panels, front | the panels that open
  handles = brass 2, steel 3, aluminium 1 | knobs, pulls, handle | what you pull
dresser; chest of drawers, bureau, drawer chest
  body = wood 5, pine 1 | cabinet, case, frame | the main box
  drawers = wood 5 | drawer, boxes, compartments | the boxes that slide out
  knobs = brass 3, wood 2, ceramic 1 | handles, pulls, knob | what you pull
nightstand; bedside table, night table, end table
  top = wood 5, glass 1 | surface, tabletop, lid | the flat top
  body = wood 5 | cabinet, case, frame | the box under the top
floor lamp; standing lamp, lamp, torchiere
  base = cast iron 3, steel 3, marble 1 | foot, stand, weight | the heavy part on the floor
  pole = steel 4, aluminium 2, brass 1 | stem, rod, column | the tall thin part
  shade = plush fabric 3, glass 2, abs plastic 1 | lampshade, cover, hood | the part around the bulb
@toys
rubber duck; bath duck, rubber ducky, toy duck
  body = rubber 5, pvc 2, latex 1 | duck body, belly, torso | the round main part
  head = rubber 5, pvc 2 | duck head, face, noggin | the top part with the face
  beak = rubber 5, pvc 2 | bill, mouth, nose | the little flat nose
teddy bear; stuffed bear, plush bear, stuffed toy
  body = plush fabric 6, foam 1 | torso, belly, trunk | the soft main part
  head = plush fabric 6 | face, bear head, noggin | the top part with the face
  eyes = abs plastic 5, glass 1 | buttons, eye, pupils | what it looks with
toy block; building block, wooden block, toy cube
  block = wood 5, abs plastic 2, foam 1 | cube, brick, piece | the whole block
lego brick; toy brick, building brick, interlocking brick
  brick = abs plastic 6 | block, piece, stud | the whole piece
balloon; party balloon, toy balloon, water balloon
  skin = latex 6, rubber 1 | membrane, shell, envelope | the thin stretchy outside
yo-yo; yoyo, spinning top, toy top
  body = abs plastic 4, wood 2, aluminium 1 | discs, shell, halves | the two spinning halves
  string = nylon 4, plush fabric 2 | cord, thread, line | what it hangs from
toy car; model car, die-cast car, matchbox car
  body = steel 2, abs plastic 4, tin 1 | shell, car body, chassis | the car shape
  wheels = rubber 3, abs plastic 3 | tyres, tires, wheel | what it rolls on
doll; baby doll, fashion doll, figurine
  body = pvc 4, abs plastic 2, plush fabric 1 | torso, trunk, limbs | the main figure
  hair = nylon 5 | wig, locks, tresses | what is on its head
  dress = plush fabric 6 | clothes, outfit, clothing | what it wears
play-doh figure; clay figure, modelling clay toy, plasticine figure
  figure = plasticine 5, clay 2 | body, shape, blob | the squishy shape
slinky; spring toy, coil toy
  coil = steel 4, abs plastic 2 | spring, helix, spiral | the springy coil
rocking horse; hobby horse, toy horse
  horse = wood 5, abs plastic 1 | body, figure, head | the horse shape
  rockers = wood 5 | runners, base, curves | the curved parts it rocks on
kite; box kite, diamond kite
  sail = nylon 6, plush fabric 1 | canopy, cover, skin | the cloth that catches the wind
  frame = carbon fiber 3, bamboo 3, wood 1 | spars, sticks, spine | the thin rods inside
marble toy; glass marble, marbles, shooter marble
  marble = glass 6, ceramic 1 | ball, sphere, bead | the little ball
@sports
soccer ball; football, ball, futsal ball
  shell = leather 3, pvc 3, rubber 2 | cover, skin, panels | the outside
baseball bat; bat, softball bat, cricket bat
  barrel = wood 4, aluminium 3 | body, hitting end, sweet spot | the thick end that hits
  handle = wood 4, aluminium 3 | grip, knob, shaft | the thin end you hold
tennis racket; racquet, badminton racket, squash racket
  frame = carbon fiber 5, aluminium 2 | head, rim, hoop | the oval rim
  strings = nylon 6 | string bed, mesh, strings bed | the tight woven mesh
  grip = rubber 3, leather 2, foam 1 | handle, grip tape, butt | the part you hold
golf club; club, driver, putter
  head = titanium 4, steel 3 | club head, clubhead, face | the end that hits the ball
  shaft = carbon fiber 4, steel 3 | rod, stem, body | the long thin part
  grip = rubber 6 | handle, grip tape, butt | the part you hold
bicycle helmet; helmet, bike helmet, cycling helmet
  shell = polycarbonate 5, abs plastic 3 | outer shell, cover, casing | the hard outside
  liner = foam 6 | padding, inner shell, lining | the soft inside
hockey stick; ice hockey stick, field hockey stick
  blade = carbon fiber 4, wood 3 | head, paddle, toe | the flat end that hits the puck
  shaft = carbon fiber 4, wood 3, aluminium 1 | stick, handle, pole | the long part you hold
dumbbell; hand weight, free weight, barbell
  weights = cast iron 5, steel 3 | plates, heads, bells | the heavy ends
  handle = steel 6 | bar, grip, shaft | the bar you hold
skateboard; board, longboard, penny board
  deck = wood 5, bamboo 1, abs plastic 1 | board, top, platform | the board you stand on
  wheels = polypropylene 2, rubber 5 | wheel, tires, rollers | what it rolls on
  trucks = aluminium 6, steel 1 | axles, truck, hangers | the metal axles
ski; skis, snow ski, cross-country ski
  ski = carbon fiber 3, wood 3, aluminium 1 | board, body, plank | the long board
  bindings = abs plastic 4, aluminium 2 | binding, clamp, boot holder | what holds the boot
boxing glove; glove, sparring glove, mitt
  shell = leather 5, pvc 2 | cover, outside, skin | the outside
  padding = foam 6 | filling, cushion, stuffing | the soft inside
basketball; ball, netball
  shell = rubber 5, leather 2 | cover, skin, panels | the outside
fishing rod; fishing pole, rod, angling rod
  rod = carbon fiber 4, bamboo 2, carbon fibre 2 | blank, pole, shaft | the long flexible part
  reel = aluminium 3, abs plastic 3 | spool, winder, crank | the winder with the line
  handle = cork 4, foam 2 | grip, butt, handle grip | the part you hold
yoga mat; exercise mat, gym mat, mat
  mat = foam 4, rubber 3, pvc 1 | pad, sheet, surface | the mat
frisbee; flying disc, disc
  disc = polypropylene 4, abs plastic 2, rubber 1 | body, rim, disk | the whole disc
trophy; cup, award, prize cup
  cup = brass 3, gold 2, silver 2, tin 1 | bowl, figure, top | the shiny top
  base = marble 3, wood 3, abs plastic 1 | plinth, stand, foot | the block at the bottom
@food
apple; red apple, green apple, crab apple
  flesh = plant tissue 6 | body, fruit, pulp | the part you eat
  stem = wood 3, plant tissue 3 | stalk, stick, twig | the little stick on top
banana; plantain, banana fruit
  peel = plant tissue 6 | skin, rind, outside | the outside you throw away
  flesh = plant tissue 6 | fruit, pulp, inside | the soft part you eat
loaf of bread; bread, baguette, bread loaf
  crumb = foam 5, dough 1 | inside, soft part, middle | the soft inside
  crust = foam 4, dough 1 | outside, shell, skin | the brown outside
birthday cake; cake, sponge cake, layer cake
  sponge = foam 5, dough 1 | cake, layers, body | the soft cake inside
  frosting = butter 4, gelatin 1 | icing, cream, topping | what covers it
jelly dessert; jello, gelatin dessert, panna cotta
  jelly = gelatin 6 | dessert, body, wobble | the wobbly part
  plate = ceramic 5, glass 2 | dish, base, saucer | what it sits on
ice cream cone; ice cream, gelato, cone
  scoop = butter 3, snow 3 | ice cream, ball, top | the cold soft top
  cone = foam 3, dough 2 | wafer, cup, holder | the crispy holder
chocolate bar; candy bar, chocolate, bar of chocolate
  bar = wax 5, butter 1 | chocolate, block, body | the whole bar
pizza; pizza slice, flatbread, pizza pie
  base = dough 6 | dough, crust, bottom | the bottom it is built on
  cheese = butter 4, dough 1 | topping, toppings, mozzarella | what is on top
gummy bear; gummy candy, jelly bean, wine gum
  candy = gummy candy 6 | body, bear, sweet | the chewy sweet
marshmallow treat; marshmallow, s'more
  marshmallow = marshmallow 6 | puff, body, treat | the soft puff
carrot; carrots, parsnip, root vegetable
  root = plant tissue 6 | body, carrot, flesh | the part you eat
  leaves = plant tissue 6 | greens, top, tops | the green top
watermelon; melon, cantaloupe
  rind = plant tissue 6 | skin, shell, peel | the hard green outside
  flesh = plant tissue 5, water 1 | pulp, inside, fruit | the juicy inside
egg; hen's egg, raw egg, chicken egg
  shell = ceramic 5, bone 1 | eggshell, outside, casing | the thin hard outside
  white = water 3, gelatin 2 | egg white, albumen, inside | the runny inside
  yolk = honey 3, water 2 | yellow, core, center | the yellow middle
butter stick; butter, block of butter, pat of butter
  butter = butter 6 | block, stick, pat | the whole block
cheese wheel; cheese, wheel of cheese, block of cheese
  cheese = butter 4, wax 2 | body, wheel, paste | the cheese itself
  rind = wax 5, leather 1 | skin, coating, crust | the outer skin
pancake stack; pancakes, stack of pancakes, flapjacks
  pancakes = foam 4, dough 3 | stack, cakes, pancake | the soft cakes
  syrup = syrup 6, honey 1 | topping, sauce, drizzle | what is poured on top
@containers
water bottle; bottle of water, plastic bottle, drink bottle
  bottle = polypropylene 3, abs plastic 2, stainless steel 2, glass 1 | body, container, flask | holds a drink
  cap = polypropylene 5, abs plastic 2 | lid, top, cork | the top that closes it
  water = water 6 | contents, drink, liquid | what is inside it
wine bottle; bottle of wine, wine, champagne bottle
  bottle = glass 6 | body, container, vessel | the part that holds the wine
  cork = cork 6 | stopper, cap, plug | what closes the neck
  wine = water 6 | contents, drink, liquid | what is inside it
milk carton; jug of milk, milk jug, milk bottle
  jug = polypropylene 5, glass 1 | container, body, carton | the container
  milk = milk 6 | contents, drink, liquid | what is inside it
soda can; can of soda, drink can, pop can
  can = aluminium 6 | body, shell, tin | the thin metal body
  soda = water 6 | contents, drink, liquid | what is inside it
food can; tin can, can of beans, soup can
  can = tin 3, steel 4 | body, shell, tin | the metal body
  food = water 3, rice 2 | contents, beans, filling | what is inside it
paint can; paint tin, can of paint, paint bucket
  can = steel 5, tin 2 | body, tin, pail | the metal body
  paint = olive oil 3, water 3 | contents, liquid, filling | what is inside it
jar of honey; honey jar, honey pot, jar
  jar = glass 6, ceramic 1 | pot, container, vessel | the glass container
  lid = tin 3, steel 2, abs plastic 2 | cap, top, cover | the top that closes it
  honey = honey 6 | contents, filling, liquid | what is inside it
jam jar; jar of jam, mason jar, preserve jar
  jar = glass 6 | pot, container, vessel | the glass container
  lid = tin 3, steel 3 | cap, top, cover | the top that closes it
  jam = gelatin 3, syrup 3 | jelly, contents, preserve | what is inside it
sandbox; sand pit, sandpit, sand box
  frame = wood 5, abs plastic 2 | box, walls, border | the low walls
  sand = sand 6 | contents, filling, grains | what fills it
bucket; pail, bucket of water, water pail
  pail = abs plastic 3, polypropylene 2, steel 2 | body, bucket, tub | the round container
  handle = steel 4, abs plastic 2 | bail, grip, loop | what you carry it by
  water = water 5, sand 1 | contents, liquid, filling | what is inside it
hourglass; sand timer, egg timer, sandglass
  frame = wood 5, brass 2 | stand, casing, ends | the two ends and posts
  bulbs = glass 6 | glass, chambers, bulb | the two clear halves
  sand = sand 6 | grains, filling, contents | what runs through it
aquarium; fish tank, tank, fishbowl
  tank = glass 5, acrylic 3 | walls, glass, box | the clear walls
  water = water 6, seawater 2 | contents, liquid, filling | what fills it
  gravel = gravel 6 | pebbles, bottom, substrate | the stones at the bottom
flower pot; plant pot, planter, pot
  pot = ceramic 5, abs plastic 2, concrete 1 | container, body, vessel | the container
  soil = soil 6 | dirt, earth, contents | what the plant grows in
  plant = plant tissue 6 | flower, leaves, stem | what grows in it
thermos; vacuum flask, flask, insulated bottle
  body = stainless steel 6, abs plastic 1 | bottle, flask, shell | the insulated body
  lid = abs plastic 4, stainless steel 2 | cap, cup, top | the top that screws on
  coffee = water 6 | drink, contents, liquid | what is inside it
cookie jar; biscuit jar, candy jar, treat jar
  jar = ceramic 4, glass 3 | pot, container, vessel | the container
  lid = ceramic 4, glass 2, cork 1 | cap, top, cover | the top
  cookies = sugar 3, dough 3 | contents, biscuits, treats | what is inside it
@garden
shovel; spade, garden spade, digging shovel
  blade = steel 6 | scoop, pan, head | the part that digs
  shaft = wood 4, fiberglass 2, steel 1 | handle, pole, stick | the long part
  grip = abs plastic 3, wood 2 | handle grip, top, d-grip | the part you hold at the top
rake; garden rake, leaf rake, lawn rake
  head = steel 4, abs plastic 3 | tines, teeth, prongs | the toothed end
  handle = wood 5, fiberglass 1, aluminium 1 | pole, shaft, stick | the long part you hold
watering can; watering pot, sprinkling can
  body = abs plastic 4, steel 2, polypropylene 2 | can, tank, vessel | the part that holds the water
  spout = abs plastic 4, steel 2 | nozzle, rose, neck | where the water comes out
  water = water 6 | contents, liquid, filling | what is inside it
garden hose; hose, hosepipe, water hose
  hose = pvc 3, rubber 4 | tube, pipe, line | the long flexible tube
  nozzle = brass 3, abs plastic 3 | spray head, tip, sprayer | the end that sprays
wheelbarrow; barrow, garden cart
  tray = steel 4, abs plastic 3 | bucket, tub, bin | the part that holds the load
  wheel = rubber 5 | tyre, tire, wheels | what it rolls on
  handles = wood 4, steel 3 | arms, shafts, grips | the parts you push
pruning shears; secateurs, garden shears, pruners
  blades = steel 6 | jaws, cutting edge, blade | the parts that cut
  handles = aluminium 3, abs plastic 3, rubber 1 | grips, arms, handle | the parts you squeeze
garden gnome; lawn gnome, gnome statue
  figure = ceramic 4, concrete 2, abs plastic 2 | body, statue, gnome | the whole figure
birdhouse; bird box, nest box, birdhouse box
  house = wood 5, pine 2 | box, body, walls | the box birds live in
  roof = wood 5, steel 1 | top, cover, lid | the top
fence post; fence, picket fence, fence rail
  post = wood 4, pine 2, concrete 1, steel 1 | pole, stake, upright | the upright pole
stepping stone; paving stone, garden stone, flagstone
  stone = granite 4, concrete 3, marble 1 | slab, block, paver | the whole stone
@bathroom
toothbrush; tooth brush, electric toothbrush
  handle = polypropylene 4, abs plastic 2, bamboo 1 | grip, body, stem | the part you hold
  bristles = nylon 6 | brush head, head, hairs | the part that brushes
toilet; toilet bowl, lavatory, wc
  bowl = ceramic 6 | pan, basin, toilet bowl | the bowl
  seat = abs plastic 4, wood 2 | lid, ring, seat ring | the part you sit on
  water = water 6 | contents, liquid, flush water | what is inside it
bathtub; tub, bath, bath tub
  tub = acrylic 4, cast iron 2, ceramic 1 | basin, shell, body | the basin
  water = water 6 | bathwater, contents, liquid | what fills it
sink; washbasin, basin, wash basin
  basin = ceramic 5, stainless steel 2 | bowl, sink bowl, tub | the bowl
  faucet = brass 3, stainless steel 3, nickel 1 | tap, spout, mixer | where the water comes out
mirror; bathroom mirror, hand mirror, wall mirror
  glass = glass 6 | mirror glass, pane, surface | the reflecting pane
  frame = wood 3, aluminium 2, abs plastic 2 | border, rim, edge | what goes around it
soap bar; soap, bar of soap, bath soap
  soap = wax 4, butter 2 | bar, block, cake | the whole bar
shampoo bottle; bottle of shampoo, shampoo, conditioner bottle
  bottle = polypropylene 5, pvc 1 | body, container, vessel | the squeezable body
  cap = polypropylene 5 | lid, top, flip cap | the top that closes it
  shampoo = gelatin 2, honey 2, water 2 | contents, liquid, gel | what is inside it
bath sponge; sponge, loofah, shower sponge
  sponge = foam 6, plant tissue 1 | body, pad, scrubber | the soft squishy block
razor; safety razor, shaver, disposable razor
  blade = stainless steel 6 | razor blade, edge, head | the sharp part
  handle = abs plastic 4, stainless steel 2, aluminium 1 | grip, stem, shank | the part you hold
hairbrush; hair brush, comb, paddle brush
  bristles = nylon 5, plush fabric 1 | pins, teeth, hairs | the part that goes through hair
  handle = abs plastic 4, wood 3 | grip, body, back | the part you hold
@office
pencil; wooden pencil, graphite pencil, lead pencil
  body = wood 6 | barrel, shaft, casing | the wooden part you hold
  lead = ceramic 5 | core, graphite, tip | the part that writes
  eraser = rubber 6 | rubber, end, tip eraser | the pink end that rubs out
ballpoint pen; pen, biro, ink pen
  barrel = abs plastic 4, aluminium 2, brass 1 | body, shaft, casing | the part you hold
  cap = abs plastic 5, steel 1 | lid, top, clip | what covers the tip
stapler; desk stapler, office stapler
  body = steel 3, abs plastic 4 | arm, top, housing | the part you press
  base = steel 3, abs plastic 3, rubber 1 | bottom, foot, anvil | the part on the desk
scissors; pair of scissors, shears, craft scissors
  blades = stainless steel 6, steel 2 | blade, cutting edge, edges | the parts that cut
  handles = abs plastic 4, polypropylene 2, steel 1 | grips, loops, rings | the loops for your fingers
desk lamp; reading lamp, table lamp, lamp
  base = cast iron 3, steel 2, abs plastic 2 | foot, stand, weight | the part on the desk
  arm = aluminium 3, steel 3 | neck, stem, pole | the bendy part
  shade = aluminium 3, steel 2, abs plastic 2 | head, hood, cover | the part around the bulb
ruler; rule, measuring stick, straightedge
  ruler = wood 3, abs plastic 3, stainless steel 2, acrylic 1 | strip, stick, body | the whole strip
paperweight; desk weight, glass paperweight
  weight = glass 5, brass 2, granite 1 | body, dome, globe | the heavy little dome
computer mouse; mouse, wireless mouse, gaming mouse
  shell = abs plastic 6 | body, case, housing | the part your hand rests on
  wheel = rubber 4, abs plastic 2 | scroll wheel, scroller, roller | the wheel you scroll with
keyboard; computer keyboard, keypad, typewriter keyboard
  keys = abs plastic 6 | keycaps, buttons, key | what you press
  case = abs plastic 4, aluminium 2 | body, frame, housing | the part the keys sit in
coffee cup lid; paper cup, takeaway cup, to-go cup
  lid = polypropylene 5 | top, cap, cover | the snap-on top
  coffee = water 6 | drink, contents, liquid | what is inside it
@vehicle parts
car tire; tire, tyre, car tyre
  tread = rubber 6 | rubber, tire tread, casing | the part that touches the road
  rim = aluminium 4, steel 3 | wheel rim, hub, alloy wheel | the metal wheel inside
steering wheel; wheel, car steering wheel
  rim = leather 3, abs plastic 3, polyurethane foam 1 | ring, grip, wheel rim | the ring you hold
  hub = abs plastic 4, aluminium 2 | center, airbag cover, boss | the middle part
car door; door, vehicle door, truck door
  panel = steel 5, aluminium 2 | skin, shell, outer panel | the outside sheet
  window = glass 6 | glass, pane, windowpane | the clear part you look through
  trim = abs plastic 4, leather 1 | lining, inner panel, upholstery | the inside covering
car seat; seat, bucket seat, driver's seat
  cushion = foam 6 | padding, seat cushion, base | the soft part you sit on
  cover = leather 3, plush fabric 3 | upholstery, fabric, covering | the outside
  frame = steel 6 | base frame, rails, structure | the hidden metal structure
bicycle; bike, road bike, mountain bike
  frame = aluminium 4, steel 3, carbon fiber 2, titanium 1 | tubes, body, chassis | the main triangle
  tires = rubber 6 | wheels, tyres, tire | what it rolls on
  saddle = leather 3, foam 3, abs plastic 1 | seat, bike seat, perch | the part you sit on
bumper; car bumper, fender, bumper bar
  bumper = polypropylene 4, abs plastic 2, steel 1 | cover, fascia, bar | the whole bumper
side mirror; wing mirror, rear-view mirror, door mirror
  housing = abs plastic 5 | casing, shell, cover | the shell around it
  glass = glass 6 | mirror glass, mirror, pane | the reflecting glass
engine block; engine, motor block, cylinder block
  block = cast iron 4, aluminium 4 | casing, body, housing | the heavy main block
brake disc; brake rotor, disc brake, rotor
  disc = cast iron 6, steel 1 | rotor, disk, plate | the round plate
motorcycle helmet; crash helmet, motorbike helmet, full-face helmet
  shell = polycarbonate 4, carbon fiber 2, fiberglass 2 | outer shell, cover, casing | the hard outside
  visor = polycarbonate 6 | shield, face shield, screen | the clear part in front of the eyes
  liner = foam 6 | padding, lining, inner shell | the soft inside
@jewellery
wedding ring; ring, band, engagement ring
  band = gold 5, silver 2, titanium 1, platinum 0 | ring, hoop, shank | the metal loop
  stone = glass 3, ceramic 1 | gem, diamond, jewel | the sparkling stone
necklace; chain, pendant necklace, choker
  chain = gold 3, silver 3, stainless steel 2 | links, cord, strand | the chain around the neck
  pendant = silver 3, gold 3, glass 1 | charm, locket, medallion | what hangs from it
bracelet; bangle, wristband, charm bracelet
  band = silver 3, gold 2, leather 2, stainless steel 1 | chain, strap, loop | the part around the wrist
wristwatch; watch, wrist watch, pocket watch
  case = stainless steel 5, gold 1, titanium 1 | body, housing, bezel | the round part with the face
  strap = leather 4, stainless steel 2, silicone 2 | band, bracelet, wristband | the part around the wrist
  crystal = glass 6 | face, glass, lens | the clear cover over the dial
earring; earrings, stud, hoop earring
  hoop = gold 3, silver 3, stainless steel 1 | loop, ring, stud | the metal part
brooch; pin, lapel pin, badge
  brooch = silver 3, gold 2, brass 2 | body, pin, clasp | the whole pin
crown; tiara, diadem, coronet
  band = gold 5, silver 2, brass 1 | circlet, ring, base | the ring around the head
  jewels = glass 4, ceramic 1 | gems, stones, jewel | the sparkling stones
medal; medallion, coin, gold medal
  disc = bronze 3, brass 3, silver 2, gold 1 | medal, coin, face | the metal disc
  ribbon = nylon 4, plush fabric 3 | strap, band, lanyard | the strap it hangs on
@instruments
acoustic guitar; guitar, classical guitar, folk guitar
  body = wood 6 | soundboard, top, sound box | the hollow part that resonates
  neck = wood 6 | fretboard, fingerboard, headstock | the long part with the frets
  strings = steel 4, nylon 3 | string, wires, strings set | what you pluck
violin; fiddle, viola, cello
  body = wood 6 | soundbox, belly, top | the hollow part that resonates
  neck = wood 6 | fingerboard, scroll, fretboard | the long part you finger
  strings = steel 4, nylon 2 | string, wires, gut | what the bow plays
piano; grand piano, upright piano, keyboard piano
  case = wood 6 | cabinet, body, lid | the big wooden box
  keys = abs plastic 3, wood 2, bone 1 | keyboard, key, ivories | what you press
  frame = cast iron 6 | plate, harp, iron frame | the heavy frame inside
trumpet; cornet, bugle, flugelhorn
  body = brass 6, silver 1 | tubing, horn, bell | the coiled tube
  mouthpiece = brass 5, silver 2 | mouth piece, mouthpiece cup, rim | where you blow
drum; snare drum, bass drum, tom drum
  shell = wood 4, steel 2, acrylic 1 | body, barrel, drum shell | the round body
  head = polycarbonate 3, leather 2 | drumhead, skin, membrane | the skin you hit
  rims = steel 5 | hoops, rim, hoop | the metal rings
drumstick; drum stick, drumsticks
  stick = wood 6, carbon fiber 1 | shaft, rod, body | the whole stick
flute; piccolo, transverse flute
  tube = silver 4, nickel 2, brass 2 | body, pipe, barrel | the long tube
  keys = silver 4, nickel 3 | pads, buttons, key | what your fingers press
recorder; tin whistle, penny whistle
  body = abs plastic 5, wood 3 | tube, pipe, barrel | the tube you blow into
xylophone; glockenspiel, marimba, vibraphone
  bars = wood 4, aluminium 2, steel 1 | keys, slats, bar | the bars you strike
  frame = wood 5, steel 1 | stand, base, body | what holds the bars
harmonica; mouth organ, blues harp
  cover = stainless steel 4, brass 2, chrome steel 1 | covers, shell, plates | the outer shell
  comb = abs plastic 3, wood 3 | body, core, chambers | the middle part
church bell; bell, bronze bell, hand bell
  bell = bronze 6, brass 2, cast iron 1 | body, shell, mouth | the ringing cup
  clapper = cast iron 4, steel 2 | tongue, striker, hammer | the part that swings and strikes
cymbal; crash cymbal, hi-hat, gong
  cymbal = bronze 5, brass 3 | disc, plate, bell | the metal disc
@other
thermometer; glass thermometer, fever thermometer, mercury thermometer
  tube = glass 6 | glass tube, stem, bulb | the thin clear tube
  liquid = mercury 4, water 2 | fluid, column, mercury | what rises inside it
fishing sinker; sinker, fishing weight, plumb bob
  weight = lead 5, steel 2, brass 1 | sinker, body, bob | the small heavy weight
copper pipe; pipe, water pipe, plumbing pipe
  pipe = copper 3, pvc 3, steel 2 | tube, conduit, duct | the hollow tube
candle; wax candle, pillar candle, taper candle
  body = wax 6 | candle body, stick, column | the part that burns
  holder = brass 3, glass 2, ceramic 2 | candlestick, stand, dish | what it stands in
snowman; snow figure, snow sculpture
  body = snow 6 | snowballs, base, torso | the big balls of snow
  nose = plant tissue 5 | carrot, carrot nose, beak | the orange nose
sandcastle; sand castle, sand fort
  castle = wet sand 6 | towers, walls, body | the sand building
  flag = plush fabric 3, abs plastic 2 | banner, pennant, flag on top | what sticks out of the top
statue; sculpture, bust, figurine statue
  figure = marble 3, bronze 3, granite 2 | body, figure, bust | the carved figure
  plinth = granite 4, marble 2, concrete 2 | base, pedestal, stand | the block it stands on
umbrella; parasol, brolly, rain umbrella
  canopy = nylon 6 | cover, fabric, shade | the part that keeps the rain off
  shaft = steel 4, aluminium 2, carbon fiber 1 | pole, stick, rod | the central pole
  handle = abs plastic 3, wood 3 | grip, crook, hook | the part you hold
vase; flower vase, urn, jug vase
  vase = ceramic 4, glass 4 | body, vessel, pot | the container
  water = water 6 | contents, liquid, filling | what is inside it
  flowers = plant tissue 6 | bouquet, flower, stems | what stands in it
picture frame; photo frame, frame, painting frame
  frame = wood 5, aluminium 2, abs plastic 1 | border, molding, edge | what goes around the picture
  glass = glass 5, acrylic 2 | pane, front, cover | the clear front
broom; sweeping brush, push broom, besom
  bristles = nylon 3, polypropylene 3, plant tissue 1 | brush, head, straw | the part that sweeps
  handle = wood 5, aluminium 2 | stick, pole, shaft | the long part you hold
bell pepper; pepper, capsicum, sweet pepper
  flesh = plant tissue 6 | body, wall, skin | the crunchy body
  stem = plant tissue 6 | stalk, top, cap | the green top
pillow; cushion, throw pillow, bed pillow
  filling = foam 4, plush fabric 3 | stuffing, core, padding | the soft inside
  cover = plush fabric 6 | case, pillowcase, slip | the outside
flashlight; torch, pocket torch, lantern
  body = aluminium 5, abs plastic 3 | barrel, tube, casing | the tube you hold
  lens = acrylic 4, glass 2, polycarbonate 1 | glass, window, front | the clear front
key; house key, door key, car key
  key = brass 4, nickel 2, steel 2 | blade, bit, body | the whole key
padlock; lock, combination lock, door lock
  body = brass 3, steel 4 | case, lock body, block | the heavy block
  shackle = steel 6 | loop, hoop, bar | the U-shaped bar
horseshoe; horse shoe, lucky horseshoe
  shoe = steel 6, cast iron 1 | horseshoe, iron, arc | the U-shaped iron
chain; metal chain, bike chain, anchor chain
  links = steel 6, stainless steel 2 | link, chain, loops | the loops of the chain
leather belt; belt, waist belt, trouser belt
  strap = leather 6, nylon 1 | band, belt, strip | the long band
  buckle = brass 3, steel 3, zinc 0 | clasp, fastener, catch | the metal fastener
sneaker; shoe, trainer, running shoe
  sole = rubber 6, foam 2 | outsole, bottom, tread | the part that touches the ground
  upper = plush fabric 3, leather 3, nylon 1 | top, body, vamp | the part around your foot
backpack; rucksack, school bag, knapsack
  bag = nylon 5, plush fabric 2, leather 1 | body, pack, compartment | the main bag
  straps = nylon 5, foam 1 | shoulder straps, belts, strap | what goes over your shoulders
suitcase; luggage, travel case, trolley case
  shell = polycarbonate 4, abs plastic 3, aluminium 1 | case, body, hull | the hard outside
  handle = aluminium 4, abs plastic 2 | grip, pull, telescopic handle | what you pull it by
  wheels = rubber 3, polypropylene 3 | casters, wheel, rollers | what it rolls on
ice cube tray; ice tray, ice cube mould
  tray = silicone 4, polypropylene 3 | mould, mold, tray body | the tray
  ice = ice 6 | cubes, ice cubes, contents | what freezes in it
brick wall; wall, garden wall, stone wall
  bricks = concrete 5, granite 1 | brick, blocks, stones | the blocks
  mortar = concrete 5 | cement, grout, joints | what holds the blocks together
tree branch; branch, twig, tree limb
  wood = wood 6 | bark, limb, stick | the woody stick
  leaves = plant tissue 6 | leaf, foliage, greenery | the green leaves
rose; flower, tulip, daisy
  petals = plant tissue 6 | bloom, blossom, petal | the colourful top
  stem = plant tissue 6 | stalk, shoot, stem with thorns | the thin stalk
"""

#: Families of related categories. Held-out categories are drawn only from families, and every
#: family keeps at least one member in the lookup: a held-out object is a new object with known
#: relatives ("claw hammer" with "sledgehammer" and "mallet"), which is what the grounding can
#: generalise from. Objects without relatives are measured by leave-one-out on the train split.
FAMILIES: tuple[tuple[str, ...], ...] = (
    ("claw hammer", "sledgehammer", "mallet", "ball-peen hammer"),
    ("screwdriver", "chisel", "drill"),
    ("wrench", "pliers", "vise", "crowbar"),
    ("axe", "handsaw"),
    ("chef's knife", "bread knife", "table knife", "utility knife"),
    ("spatula", "ladle", "whisk", "tongs", "wooden spoon", "peeler", "grater"),
    ("frying pan", "saucepan", "wok", "baking tray"),
    ("kettle", "teapot", "pitcher"),
    ("mixing bowl", "cereal bowl", "colander"),
    ("coffee mug", "drinking glass", "wine glass", "thermos"),
    ("fork", "spoon", "chopsticks"),
    ("dining chair", "office chair", "armchair", "stool", "bench"),
    ("sofa", "bed", "pillow", "car seat"),
    ("dining table", "desk", "nightstand"),
    ("bookshelf", "wardrobe", "dresser"),
    ("floor lamp", "desk lamp", "flashlight"),
    ("rubber duck", "teddy bear", "doll", "toy car", "rocking horse"),
    ("toy block", "lego brick"),
    ("soccer ball", "basketball", "balloon", "marble toy"),
    ("baseball bat", "hockey stick", "golf club", "tennis racket"),
    ("bicycle helmet", "motorcycle helmet"),
    ("skateboard", "ski", "frisbee", "yoga mat"),
    ("dumbbell", "anvil", "fishing sinker", "paperweight"),
    ("apple", "banana", "watermelon", "bell pepper", "carrot"),
    ("loaf of bread", "birthday cake", "pancake stack", "pizza"),
    ("chocolate bar", "gummy bear", "marshmallow treat", "ice cream cone", "jelly dessert"),
    ("butter stick", "cheese wheel", "soap bar"),
    ("water bottle", "wine bottle", "milk carton", "shampoo bottle"),
    ("soda can", "food can", "paint can"),
    ("jar of honey", "jam jar", "cookie jar", "salt shaker"),
    ("bucket", "watering can", "flower pot", "aquarium"),
    ("hourglass", "sandbox", "thermometer"),
    ("shovel", "rake", "trowel", "pruning shears"),
    ("garden hose", "copper pipe"),
    ("toilet", "bathtub", "sink"),
    ("toothbrush", "hairbrush", "paintbrush", "broom"),
    ("razor", "scissors"),
    ("pencil", "ballpoint pen"),
    ("stapler", "computer mouse", "keyboard"),
    ("car tire", "steering wheel", "bicycle", "bumper"),
    ("car door", "side mirror", "mirror", "picture frame"),
    ("wedding ring", "earring", "necklace", "bracelet", "crown", "brooch"),
    ("medal", "trophy", "wristwatch"),
    ("acoustic guitar", "violin", "piano"),
    ("trumpet", "flute", "recorder", "harmonica"),
    ("drum", "drumstick", "xylophone", "cymbal", "church bell"),
    ("statue", "garden gnome", "stepping stone"),
    ("key", "padlock", "chain", "horseshoe"),
    ("sneaker", "backpack", "suitcase", "leather belt"),
    ("rose", "tree branch"),
    ("snowman", "sandcastle"),
    ("engine block", "brake disc"),
    ("fence post", "brick wall", "birdhouse", "ladder"),
    ("umbrella", "kite"),
    ("tape measure", "ruler"),
    ("egg", "ice cube tray"),
    ("candle", "bath sponge"),
)
#: Dataset categories (``dataset.HELDOUT_CATEGORIES``) and the issue's named examples: held out.
FORCED_HELDOUT = (
    "axe",
    "wine glass",
    "shovel",
    "bench",
    "hourglass",
    "claw hammer",
    "soda can",
    "copper pipe",
    "fishing sinker",
    "thermometer",
    "spatula",
)
HELDOUT_SHARE = 0.2  # hash-drawn share of the other family members held out
TEST_SHARE = 0.18  # hash-drawn share of the rest scored as test


@dataclass(frozen=True)
class PartKnow:
    name: str
    words: tuple[str, ...]  # other names of the part; the last one is held out when there are >= 2
    materials: tuple[tuple[str, float], ...]  # (TABLE material name, weight), usual first
    descriptions: tuple[str, ...]  # what the part is, without material words

    @property
    def usual(self) -> str:
        return max(self.materials, key=lambda t: t[1])[0]

    @property
    def lookup_words(self) -> tuple[str, ...]:
        """Part names the grounding may look up: the name and all synonyms but the held-out one."""
        return (self.name, *(self.words[:-1] if len(self.words) >= 2 else self.words))

    @property
    def heldout_words(self) -> tuple[str, ...]:
        return self.words[-1:] if len(self.words) >= 2 else ()


@dataclass(frozen=True)
class ObjectKnow:
    name: str
    group: str
    words: tuple[str, ...]  # other names people use
    parts: tuple[PartKnow, ...]

    @property
    def all_words(self) -> tuple[str, ...]:
        return (self.name, *self.words)


def _material_aliases() -> dict[str, str]:
    out: dict[str, str] = {}
    for m in TABLE:
        for n in m.all_names:
            out.setdefault(n.lower(), m.name)
    return out


def _parse(text: str) -> tuple[ObjectKnow, ...]:
    alias = _material_aliases()
    objs: list[ObjectKnow] = []
    group = ""
    cur: tuple[str, tuple[str, ...], list[PartKnow]] | None = None

    def close() -> None:
        if cur is not None:
            objs.append(ObjectKnow(cur[0], group_of[cur[0]], cur[1], tuple(cur[2])))

    group_of: dict[str, str] = {}
    for raw in text.splitlines():
        if not raw.strip():
            continue
        if raw.startswith("@"):
            close()
            cur = None
            group = raw[1:].strip()
            continue
        if not raw.startswith(" "):
            close()
            name, _, syn = raw.partition(";")
            name = name.strip()
            group_of[name] = group
            cur = (name, tuple(s.strip() for s in syn.split(",") if s.strip()), [])
            continue
        if cur is None:
            raise ValueError(f"objects: part line before any category: {raw!r}")
        head, _, rest = raw.partition("=")
        fields = [f.strip() for f in rest.split("|")]
        mats: list[tuple[str, float]] = []
        for item in fields[0].split(","):
            word, _, w = item.strip().rpartition(" ")
            weight = float(w)
            if weight <= 0:
                continue  # a weight of 0 documents a material the table lacks
            if word.lower() not in alias:
                raise ValueError(f"objects: {cur[0]}/{head.strip()}: unknown material {word!r}")
            mats.append((alias[word.lower()], weight))
        words = tuple(s.strip() for s in fields[1].split(",") if s.strip()) if len(fields) > 1 else ()
        desc = tuple(s.strip() for s in fields[2].split(";") if s.strip()) if len(fields) > 2 else ()
        cur[2].append(PartKnow(head.strip(), words, tuple(mats), desc))
    close()
    names = [o.name for o in objs]
    if len(set(names)) != len(names):
        raise ValueError("objects: duplicate category names")
    return tuple(objs)


_FULL_TEXT = _TEXT + objects_more.TEXT  # the first table and the second (objects_more.py)
FAMILIES = FAMILIES + objects_more.FAMILIES
OBJECTS: tuple[ObjectKnow, ...] = _parse(_FULL_TEXT)
OBJECT_INDEX = {o.name: i for i, o in enumerate(OBJECTS)}
KNOWLEDGE_SPLITS = ("train", "test", "heldout")


def _frac(name: str) -> float:
    return int(hashlib.sha1(("objects-split:" + name).encode()).hexdigest()[:8], 16) / 0xFFFFFFFF


def _splits() -> dict[str, str]:
    known = {o.name for o in OBJECTS}
    for fam in FAMILIES:
        for n in fam:
            if n not in known:
                raise ValueError(f"objects: family member {n!r} is not a category")
    held = set()
    for fam in FAMILIES:
        out = [n for n in fam if n in FORCED_HELDOUT or _frac(n) < HELDOUT_SHARE]
        if len(out) == len(fam):  # every family keeps a member in the lookup
            keep = max((n for n in fam if n not in FORCED_HELDOUT), key=_frac)
            out.remove(keep)
        held.update(out)
    res = {}
    for o in OBJECTS:
        if o.name in held:
            res[o.name] = "heldout"
        else:
            f = _frac("test:" + o.name)
            res[o.name] = "test" if f < TEST_SHARE else "train"
    return res


_SPLIT: dict[str, str] = {}


def split_of(name: str) -> str:
    """'train', 'test' or 'heldout' for a category (deterministic)."""
    if not _SPLIT:
        _SPLIT.update(_splits())
    return _SPLIT[name]


def objects_in(split: str) -> tuple[ObjectKnow, ...]:
    if split not in KNOWLEDGE_SPLITS:
        raise ValueError(f"split must be one of {KNOWLEDGE_SPLITS}, got {split!r}")
    return tuple(o for o in OBJECTS if split_of(o.name) == split)


def lookup_objects() -> tuple[ObjectKnow, ...]:
    """What the grounding looks up: train and test categories; held-out ones never."""
    return tuple(o for o in OBJECTS if split_of(o.name) != "heldout")


def knowledge_digest() -> str:
    """A hash of the knowledge text, the split rule and the material table (embedding cache key)."""
    h = hashlib.sha1(_FULL_TEXT.encode())
    h.update(repr((FORCED_HELDOUT, HELDOUT_SHARE, TEST_SHARE, FAMILIES)).encode())
    h.update(repr([(m.name, m.all_names, m.adjectives) for m in TABLE]).encode())
    return h.hexdigest()[:16]
